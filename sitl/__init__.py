"""Software-in-the-loop plant for the Explorer USV: hull, actuators, environment, runners."""
