"""Training the bundled detector: its data (rendered and real frames), its network and the command
that rebuilds it."""
