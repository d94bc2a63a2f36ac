"""Patient-side process: the slave station behind the link."""
