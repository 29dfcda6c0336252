"""The evaluation harness (issue 13): `elle eval`. See eval/harness/run.py."""
