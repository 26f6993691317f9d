//! sherd-sift
