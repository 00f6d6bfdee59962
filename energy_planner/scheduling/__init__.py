"""Energy-optimal scheduling of tasks over several robots (thesis chapter 4)."""
