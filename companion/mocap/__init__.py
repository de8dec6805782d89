"""Motion-capture input: the OptiTrack NatNet client (:mod:`companion.mocap.natnet`),
adapters through the ``motioncapture`` package (:mod:`companion.mocap.motioncapture_adapter`),
and the frames they produce (:mod:`companion.mocap.frames`), already in NED."""
