"""Pictures a person looks at: figures (matplotlib, off pyplot), animated replays, and the
pygame window. Nothing in the core imports this package."""
