# The Kinetics Toolkit session's pointer (/work/shared/data/ktk/SOURCE.md: the probe's published
# calibration). Metres, in the probe's own frame; the tip is the origin.
name: ktk_probe
markers:
  Probe1: [0.0021213, -0.0158328, 0.0864285]
  Probe2: [0.0021213, 0.0158508, 0.0864285]
  Probe3: [0.0020575, 0.0160096, 0.1309445]
  Probe4: [0.0021213, 0.0161204, 0.1754395]
  Probe5: [0.0017070, -0.0155780, 0.1753805]
  Probe6: [0.0017762, -0.0156057, 0.1308888]
