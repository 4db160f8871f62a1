"""Scenes: TOML files that describe a run (design/scenes.md), validated into frozen
dataclasses (schema), built into systems (build), run with records, checkpoints and
resume (runner), reported into a results folder (report). Shipped scenes are the
``*.toml`` files of this package."""
