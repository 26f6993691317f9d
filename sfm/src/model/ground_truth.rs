//! Ground-truth camera readers: Middlebury `*_par.txt` and Strecha `.camera` folders.
