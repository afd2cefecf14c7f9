"""An example traction plugin package: an estimator and a controller."""
