#pragma once
// The build options of any head, from analyse_head() (issue 12): the sockets it found
// left out of the surface, its parts' rules, and the jaw, so that `facerelay-rig build`
// needs no vertex ranges. On the ICT kit these reproduce ict_rig_build_options()'s
// ranges part for part (tests/core/head_analysis_test.cpp); the sockets left out are the
// kit's 11248–14061 and the inner lips' hidden faces.

#include "core/head_analysis.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/rig_builder.h"

namespace facerelay {

/// The ICT kit's jaw hinge, measured on its generic neutral (rig_builder.h, JawOptions):
/// from the JAW_R_BACK–JAW_L_BACK midpoint, 1.81 cm up and 3.35 cm back, with those two
/// markers 13.113 cm apart. Another head takes the same offset in its own frame
/// (HeadAnalysis::up, forward), scaled by its own JAW_*_BACK distance over the kit's.
inline constexpr double kIctHingeUpCm = 1.81;
inline constexpr double kIctHingeBackCm = 3.35;
inline constexpr double kIctJawBackWidthCm = 13.113;

/// RigBuildOptions for `mesh` from its analysis:
/// - surface.excluded_vertices: analysis.excluded, which follow the skin vertex nearest
///   along the edges (PartFollow::connected_skin: the inner lips follow their own lip);
/// - eyeballs and the upper inner mouth: PartFollow::still; the lower inner mouth:
///   PartFollow::jaw; the parts reaching both: PartFollow::jaw_or_still, with the lower
///   and upper parts as the jaw's and the head's references (without both, the part's
///   vertices below the mouth corners turn with the jaw and the rest stay still);
///   attached parts follow the nearest skin vertex;
/// - the jaw: its markers are CHIN_C and LL_C where the layout has them (else the
///   middle lower-lip marker), turning about the hinge of JAW_R_BACK and JAW_L_BACK
///   placed as on the kit (kIctHinge*); without those markers the jaw moves with its
///   markers' mean (JawOptions::hinge_markers empty). The seed distance scales likewise.
/// Everything else is RigBuildOptions' default.
/// \pre analysis = analyse_head(mesh, layout, …).
RigBuildOptions head_rig_build_options(const PolygonMesh& mesh, const MarkerLayout& layout,
                                       const HeadAnalysis& analysis);

}  // namespace facerelay
