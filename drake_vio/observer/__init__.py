"""The HybridObserver block (docs/math.md §2)."""
