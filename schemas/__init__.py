"""The shared vocabulary: message definitions, topics and the trial-file contract."""
