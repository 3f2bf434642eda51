"""Interfaces: the command line, the Gymnasium adapter, export, the replay page. The top layer."""
