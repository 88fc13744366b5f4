"""Musculoskeletal arm models over MuJoCo (built with ``dm_control.mjcf``)."""
