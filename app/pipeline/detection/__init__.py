"""Detection: the detectors, their registry, injected detections.

`base` holds what every detector shares (causes, detections, the observation, the protocol),
`wheels` and `oracle` one detector each, `bank` the registry and the fake-detection publisher.
"""
