"""mcdem: multi-contact discrete element engine for strongly deformed soft spheres."""
