"""Seeing a run: logs that Foxglove and Rerun open (:mod:`mpic.viz.export`), the live stream of
a running simulation or robot (:mod:`mpic.viz.live`) and the interactive viewer
(:mod:`mpic.viz.viewer`).  Needs the ``viz`` extra (foxglove-sdk, rerun-sdk)."""
