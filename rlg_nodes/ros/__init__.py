"""The ROS plumbing every node shares: node parameters and their descriptors, the lifecycle
base, stamp and input checks, launch profiles, stop signals, CDR templates, message helpers,
latency statistics and scheduling priority. Nothing here is a node."""
