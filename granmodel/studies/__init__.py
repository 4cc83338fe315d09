"""Studies built on the pipeline: warm-started sweeps over any field and one-dimensional maximisation."""
