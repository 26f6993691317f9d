//! `sherd run`: the artefact folder through every stage, with resume (work in progress).
