"""A subject's experiment: settings, sessions, adaptation and summaries."""
