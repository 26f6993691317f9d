//! sherd-sfm
