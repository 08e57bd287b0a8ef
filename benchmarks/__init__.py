"""Closed-loop benchmark: controller, cases, runner, metrics and the command-line interface."""
