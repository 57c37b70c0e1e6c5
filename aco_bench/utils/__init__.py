"""Small helpers shared by every stage (atomic writes, content hashes, paths)."""
