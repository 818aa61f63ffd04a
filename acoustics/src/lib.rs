//! Acoustics of an ultrasonic phased array and a levitated bead. Knows nothing of robots or maps.
