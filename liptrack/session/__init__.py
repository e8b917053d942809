"""Session tools: the MCAP recorder (and its recovery), replay and CSV export,
and the 3D scenes (Foxglove, dashboard) built from recorded or live messages."""
