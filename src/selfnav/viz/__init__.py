"""Pictures (being moved here from the package root, see LAYOUT.md)."""
