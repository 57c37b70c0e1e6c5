"""CILRS-style conditional imitation learning from any registered encoder."""
