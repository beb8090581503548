"""Fleet planning: one fleet file to every aircraft's configuration bundle, and its check."""
