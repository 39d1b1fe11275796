"""The whole node graph: which processes ``bike run`` starts, with which parameters and
priorities, how a run is monitored and evaluated, and the graph benchmark."""
