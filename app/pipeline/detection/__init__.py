"""Detection: the detectors, their registry, injected detections."""
