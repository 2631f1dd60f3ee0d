"""Starting, watching and stopping the node suite (store-rig launch)."""
