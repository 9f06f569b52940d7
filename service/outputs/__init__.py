"""Outputs: what a stored result is drawn or exported as (plots and the annotated MCAP)."""
