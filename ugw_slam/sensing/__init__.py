"""From a received record z(t) to echo distances: correlation, envelope, detectors."""
