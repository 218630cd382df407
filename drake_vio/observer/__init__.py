"""The HybridObserver block (math.md §2)."""
