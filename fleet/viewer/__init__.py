"""The Rerun side of telemetry: the recorder, the live bridge, the viewer launcher and the
recording reader. The only modules that import rerun."""
