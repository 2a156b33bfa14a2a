"""The streaming pipeline: one path for files, live streams, the server and ROS.

``Pipeline`` (push frames and audio chunks, get one ``Decision`` per 250 ms data point), ``PipelineConfig``,
``Models.load`` (the run-time ONNX models, loaded once), ``make_pipeline``, ``run_file``. See docs/fusion.md.
"""

from avtl.pipeline.runner import Models, make_pipeline, run_file
from avtl.pipeline.stream import Pipeline, PipelineConfig, decisions_equal

__all__ = ["Models", "Pipeline", "PipelineConfig", "decisions_equal", "make_pipeline", "run_file"]
