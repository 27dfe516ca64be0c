"""The `report` job: statistics, tables and the paper's figures from simulated runs (and, later, real tips).

sources (adapters) -> groups (Episode, Experiment, Group; report_statistics) -> statistics (plain
array functions) -> figures, maps (matplotlib, no pyplot) and value (V from saved weights, torch).
"""
