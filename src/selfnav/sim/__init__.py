"""The simulated world and robot (being moved here from the package root, see LAYOUT.md)."""
