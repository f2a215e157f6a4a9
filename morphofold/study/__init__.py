"""Studies of a scene over settings: ``morphofold.study.accuracy`` (what accuracy costs in time)."""
