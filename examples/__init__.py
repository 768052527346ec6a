"""User-written blocks for ftcontrol: examples of the plug-in protocol (not part of the package)."""
