"""Drawing: the only place that builds pictures of the pipeline's state."""
