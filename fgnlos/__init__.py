"""fgnlos."""
