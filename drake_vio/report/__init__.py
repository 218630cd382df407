"""What a run leaves behind: figures, the Meshcat replay, output files."""
