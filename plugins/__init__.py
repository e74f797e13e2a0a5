"""kinid's built-in plugins, loaded through the same plugin manager as third-party ones.

Installed as the package ``kinid_plugins``; each module is one plugin.
"""
