"""Pure core of the tracker: tag detection and PnP, the SO(3) fusion filter, the noise relay.

No Zenoh, no wall clock, no global RNG: times are the messages' stamps, RNGs are passed in.
"""
