# client module
