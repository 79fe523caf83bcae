"""Vision pipelines of the three seed machines and the image operations they share."""
