"""avtl: audio-visual pedestrian traffic light (PTL) state detection for urban robots.

Layout (the folders show the architecture):

- ``avtl.core``: pure logic (types, colour and audio features, synchronisation, fusion).
  Knows nothing of files, sockets or ROS.
- ``avtl.media``, ``avtl.datasets``, ``avtl.models``: adapters (PyAV, dataset formats, ONNX Runtime).
- ``avtl.synth``: the synthetic crossing world (images, audio, robot videos).
- ``avtl.train``: training with Ultralytics and scikit-learn, export to ONNX (needs the ``train`` extra).
- ``avtl.evaluation``, ``avtl.pipeline``: evaluation and the streaming pipeline.
- ``avtl.cli``: the ``avtl`` command.
"""

__version__ = "0.1.0"
