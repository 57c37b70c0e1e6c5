"""The SQLite results store: runs and their evaluation episodes."""
