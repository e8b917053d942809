"""liptrack's web dashboard (Viser)."""
