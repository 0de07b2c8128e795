"""Detection: the detectors, their registry, injected detections.

`base` holds what every detector shares (causes, detections, the observation, the protocol),
`floor` turns the forward floor array's rays into world heights, `ridges` finds and judges the
ridges in them for `threshold` and `cable` (which also holds the brush-load detector),
`stranding` the high-centred detector, `wheels` and `oracle` one detector each, `bank` the
registry per detection mode and the fake-detection publisher.
"""
