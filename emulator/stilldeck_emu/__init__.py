"""StillDeck hardware-in-the-loop emulator."""
