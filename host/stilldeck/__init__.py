"""StillDeck host tool."""
