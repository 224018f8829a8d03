# bench module
